"""The guided demos: what the operator is asked to pick, step by step, and the same steps played
headless (clicks where a person would click, snapped by the session like any other)."""
