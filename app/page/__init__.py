"""The workstation page's parts: the clickable camera screens and what is drawn over them."""
