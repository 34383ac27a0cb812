"""headmon.report"""
