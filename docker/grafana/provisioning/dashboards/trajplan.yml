apiVersion: 1
providers:
  - name: trajplan
    folder: trajplan
    type: file
    disableDeletion: true
    allowUiUpdates: false
    options:
      path: /var/lib/grafana/dashboards
      foldersFromFilesStructure: false
