"""Motion variation synthesis with the Semiparametric Latent Factor Model (thesis Ch. 4)."""
