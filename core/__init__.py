"""The shared core: the state/action contract, the scan geometry and reduction, the state
builder, the map grid and the policy protocols (numpy only). sim, training, export and the
robot process (``tb3nav.runtime``) all build on it; it imports no other tb3nav subpackage."""
