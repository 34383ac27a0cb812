"""headmon.calibrate"""
