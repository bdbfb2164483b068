"""The test tree's root: pytest puts this folder on sys.path, so every test can import
the shared helpers beside it (process_helpers)."""
