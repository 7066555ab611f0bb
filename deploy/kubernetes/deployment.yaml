# One replica: one `trajplan serve` process (REST 8000, gRPC 50051), the shipped model, 2 SQP worker processes
# on 2 CPUs. No `replicas`: the HorizontalPodAutoscaler (hpa.yaml) owns the count.
#
# Stopping a pod: preStop waits 5 s while the endpoints controller and the proxies stop sending to it, then the
# container gets SIGTERM and drains: /readyz turns 503, new requests are refused, in-flight ones get
# TRAJPLAN_GRACE_PERIOD_S (20 s); then the gRPC server stops (1 s), uvicorn waits for the REST requests still
# running (0.2 s of its own pauses + its timeout_graceful_shutdown, 1 s) and the SQP workers stop (up to 5 s).
# terminationGracePeriodSeconds covers all of it: 5 + 20 + 1 + 0.2 + 1 + 5 = 32.2 <= 35 (trajplan.main; a test
# recomputes the sum from the code).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: trajplan
  labels:
    app.kubernetes.io/name: trajplan
spec:
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: trajplan
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxSurge: 1, maxUnavailable: 0}
  template:
    metadata:
      labels:
        app.kubernetes.io/name: trajplan
    spec:
      terminationGracePeriodSeconds: 35
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001                     # the image's user (docker/Dockerfile: USER 10001:10001)
        runAsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: trajplan
          image: trajplan:0.1.0
          imagePullPolicy: IfNotPresent
          # no command or args: the image's ENTRYPOINT runs `trajplan serve` on 0.0.0.0, ports 8000 and 50051
          ports:
            - {name: http, containerPort: 8000, protocol: TCP}
            - {name: grpc, containerPort: 50051, protocol: TCP}
          env:
            # as many SQP workers as CPUs in the limit (the default counts the node's cores, not the limit)
            - {name: TRAJPLAN_WORKERS, value: "2"}
            # a worker past this resident size is replaced between jobs; 2 x 512 MiB + the main process fits 2 GiB
            - {name: TRAJPLAN_WORKER_MAX_RSS_MB, value: "512"}
            - {name: TRAJPLAN_GRACE_PERIOD_S, value: "20"}
          resources:
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          securityContext:
            allowPrivilegeEscalation: false
            capabilities: {drop: [ALL]}
          startupProbe:                      # model, profiles and workers load at start: up to 120 s
            httpGet: {path: /readyz, port: http}
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:                    # 503 while starting, draining or without a ready worker
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          livenessProbe:                     # the process answers HTTP at all
            httpGet: {path: /livez, port: http}
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          lifecycle:
            preStop:
              exec: {command: ["sleep", "5"]}
