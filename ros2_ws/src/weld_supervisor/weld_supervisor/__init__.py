"""The machinery of weld_stack.py: start every node as its own process, watch them, weld,
report. See the package README for the module of each responsibility."""
