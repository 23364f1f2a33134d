"""synthetic_capture: procedural heads with known truth and a Mitsuba 3 rig that renders them."""
