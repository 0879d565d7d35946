"""Small shared helpers with no flowdet imports: atomic writes, camera sizes, tensor digests, machine facts."""
