"""The sub-commands of the ``flexjoint`` console script, one module each (``add_parser`` and ``run``).

Imports: ``flexjoint --help`` and the argument checks of every sub-command need only these modules
and the package's core (the loader, the errors, the output helpers), which ``import flexjoint``
loads anyway (0.4 s on top of the interpreter). The simulator, the experiments, the report, the
design, the benchmark, SymPy and MuJoCo (another 0.9 s together on a 2-core machine) are imported
inside the functions that run a command, on lines marked ``# lazy: CLI start-up``;
``tests/test_imports.py`` holds every function-local import of the package's own modules to such a
stated reason.
"""
