"""What crosses a process boundary: the websocket protocol, instance codec, npz and blob store."""
