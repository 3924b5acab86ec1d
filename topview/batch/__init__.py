"""The nightly batch: one isolated task per clip, run by a process pool or Ray, with a ledger and resume."""
