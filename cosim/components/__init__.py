"""Physical components, one file each, along the harvester chain."""
