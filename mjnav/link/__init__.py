"""The serial link to a vehicle: protocol (pure), vehicle emulator; the host side is
`mjnav.plants.serial`."""
