"""One module per `dsops` sub-command; see dsops/cli.py for the contract."""
