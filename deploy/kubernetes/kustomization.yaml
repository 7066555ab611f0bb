# trajplan on Kubernetes: kubectl apply -k deploy/kubernetes -n NAMESPACE (docs/deployment.md, "Kubernetes").
# The image is the one docker/Dockerfile builds; point it at your registry with
#   kustomize edit set image trajplan=REGISTRY/trajplan:0.1.0
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - deployment.yaml
  - services.yaml
  - hpa.yaml
  - pdb.yaml
  - prometheus-scrape.yaml
