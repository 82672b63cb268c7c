"""The workbench's workflows, typed: each a ``plan()`` (what will run, and its estimate: what
``--dry-run`` prints), an ``execute(plan, progress)`` and a typed result that the CLI renders
and a notebook user reads (``workbench.run(...)`` and its siblings in :mod:`workbench`)."""
