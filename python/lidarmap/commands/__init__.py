"""The handlers of ``lidarmap``'s own commands, one module per group: ``mapping`` (``demo``,
``replay``, ``localize``) and ``evaluation`` (``eval``), with ``options`` (the options and
argument types they share) and ``results`` (what a mapping command prints, writes and shows).
Every command is registered in :mod:`lidarmap.cli`."""
