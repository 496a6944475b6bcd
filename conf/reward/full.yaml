# The paper's weights (eq. 7), with the unit of the cost each multiplies (docs/reference/plant.md).
lambda_a: 100.0   # accuracy, per rad^2 (squared yaw/pitch error)
lambda_e: 1.0e-6  # energy, per deg^2/s (integrated squared motor velocity)
lambda_d: 1.0     # duration, dimensionless (1 - 1/(1 + beta t_d))
lambda_f: 2.0     # force, per N^2 (antagonist tension difference, squared)
lambda_o: 1.0     # overshoot, dimensionless (max/final displacement - 1)
beta: 0.6         # temporal discount rate of the duration cost, 1/s
duration: settling          # t_d of eqs. 9-10: "settling" (95 %) or "movement" (speed threshold)
duration_threshold_deg_s: 30.0  # speed threshold of the movement duration, deg/s
