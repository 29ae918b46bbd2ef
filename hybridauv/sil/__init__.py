"""sil stage: software in the loop (vehicle-sim and onboard as processes), MCAP recording."""
