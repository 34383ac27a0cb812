"""headmon.classify"""
