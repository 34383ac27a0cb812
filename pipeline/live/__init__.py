"""headmon.live"""
