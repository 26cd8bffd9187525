"""The operator session: operations built from picks in the images, constructions, picks from the model,
registered features and the checks before dispatch; the page and `teleservo run` both drive it."""

from app.session.session import Check, Feature, FrameSet, Offer, Prompt, Reply, Session

__all__ = ["Check", "Feature", "FrameSet", "Offer", "Prompt", "Reply", "Session"]
