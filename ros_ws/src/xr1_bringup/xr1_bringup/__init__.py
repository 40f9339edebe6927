"""xr1_bringup: launch files (launch/) and params (config/, from the repository)."""
