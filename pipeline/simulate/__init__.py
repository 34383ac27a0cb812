"""headmon.simulate"""
