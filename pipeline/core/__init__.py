"""The ground floor: errors, file digests, processes, the machine's threads and whole-folder outputs.

Imports nothing of the package's; every other layer may import it."""
