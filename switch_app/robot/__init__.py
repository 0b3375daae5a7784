"""Switch robot layer."""
