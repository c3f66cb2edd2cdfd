"""Pure control: the laws (PD, SM-ESO, RPD, PID), the estimator, the reference, the allocation.

Plain code on explicit ``dt``: no clocks, sockets, files or globals. Imports only
``groundstation.core``; the loop (``groundstation.runtime``) is the glue around it.
"""
