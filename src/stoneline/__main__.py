from stoneline.cli import _entry

_entry()
