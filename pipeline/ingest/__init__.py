"""headmon.ingest"""
