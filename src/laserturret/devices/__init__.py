"""Device drivers and their role interfaces."""
