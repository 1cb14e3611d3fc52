"""The FastAPI server: REST for animation tools, a websocket for a Kinect bridge."""
