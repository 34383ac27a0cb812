"""headmon.laps"""
