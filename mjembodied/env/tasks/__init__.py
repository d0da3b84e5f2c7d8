"""The house tasks, registered by name (see :mod:`mjembodied.env.registry`)."""
