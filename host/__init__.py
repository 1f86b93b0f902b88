"""daftc host: the per-robot controllers, the 100 Hz loop, the link to the gateway and the CLI."""
