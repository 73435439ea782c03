"""pydantic configuration of a scene."""
