description: "nominal: the plant as the controller's model"
