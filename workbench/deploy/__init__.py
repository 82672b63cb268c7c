"""Deployment: C packages of a controller's (or the estimator's, or the plant's) step, the
targets they are generated for, and the bench that times Python against C."""
