"""Code that both the server and the client import."""
