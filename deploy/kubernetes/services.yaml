# REST: a ClusterIP Service; kube-proxy balances connections, and HTTP/1.1 clients open many, so that suffices.
apiVersion: v1
kind: Service
metadata:
  name: trajplan
  labels:
    app.kubernetes.io/name: trajplan
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: trajplan
  ports:
    - {name: http, port: 8000, targetPort: http, protocol: TCP}
---
# gRPC: headless, one DNS record per ready pod, for client-side balancing of every call
# (dns:///trajplan-grpc.NAMESPACE.svc.cluster.local:50051 with the round_robin policy) or an L7 proxy.
apiVersion: v1
kind: Service
metadata:
  name: trajplan-grpc
  labels:
    app.kubernetes.io/name: trajplan
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: trajplan
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, protocol: TCP}
