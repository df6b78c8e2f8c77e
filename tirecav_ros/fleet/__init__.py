"""
Fleets of bags and design sweeps as tasks of a Dask cluster (``tirecav fleet``).

:mod:`~tirecav_ros.fleet.cluster` says where tasks run (this process, an embedded local
cluster, an existing cluster); :mod:`~tirecav_ros.fleet.replay` is the task of one bag
and its record; :mod:`~tirecav_ros.fleet.study` the task of one design point, the table
and the figure. The command line is :mod:`tirecav_ros.cli.cmd_fleet`; docs/fleet.md
says how to run it on many machines.
"""
