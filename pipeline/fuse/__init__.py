"""headmon.fuse"""
