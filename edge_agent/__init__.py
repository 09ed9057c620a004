"""One building's edge agent: thermal model, observer and consensus controller (the paper's eq. 1–15)."""
