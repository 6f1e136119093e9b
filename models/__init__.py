"""What is simulated: module topology, jigsaw curves, lattice, materials, SMA, effects."""
