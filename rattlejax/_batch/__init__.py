"""The batch machinery: the lane runner (`runner`), the disk cache of compiled chunk programs
(`cache`), the local worker pool (`pool`) and its worker processes (`worker`).

Deliberately empty: `cache` and `pool` are stdlib-only at import, and the command line imports
them before jax, so importing this package must not load anything.
"""
