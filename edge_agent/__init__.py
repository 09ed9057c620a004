"""One building's edge agent: thermal model, observer, consensus controller (eq. 1–15)."""
