"""Running planned runs (``lab.planning``): the worker processes (``workers``, forked from
``forkserver``), the progress bar (``progress``), stop signals (``signals``) and a sweep's batches
as Ray tasks (``ray_runner``, with its actor in ``ray_coordinator``). ``lab.launch`` puts them together."""
