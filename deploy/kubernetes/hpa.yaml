# Scale on CPU: the SQP workers are CPU-bound, so CPU tracks load (70 % of the 2-CPU request).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: trajplan
  labels:
    app.kubernetes.io/name: trajplan
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: trajplan
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
