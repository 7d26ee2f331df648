Header header
AlvarMarker[] markers
