# Voluntary disruptions (node drains, upgrades) take at most one replica at a time.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: trajplan
  labels:
    app.kubernetes.io/name: trajplan
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: trajplan
