"""Example tracker plug-ins for ``bpfsim track --method package.module:Factory`` (see :mod:`bpfsim.plugin`)."""
