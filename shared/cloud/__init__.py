"""Billboard clouds: vertex clustering, minimum-volume boxes, billboard planning, the asset."""
