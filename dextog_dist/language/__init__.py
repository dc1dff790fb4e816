"""Task descriptions (templates over action/part/affordance) and the frozen text encoder."""
