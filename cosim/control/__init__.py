"""The local controller C of the report's motion scheme (figure 3.1): design and runtime."""
