"""headmon command line (click)."""
